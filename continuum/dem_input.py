"""The DEM's forcing and layer, read without importing ``harness``: from the one small file the
harness writes for the continuum, in one schema.

The schema (``RUN_DIR/flow_state.json``, written by ``drumrheo tracks``/``compare``; the same
keys without the measured part are what ``harness.dem.spec.Spec.continuum_input()`` gives for a
spec, which the ``drumrheo`` command hands over for ``continuum response|periodic --spec``)::

    name, scene ("drum" | "layer"), forcing [[A m, f Hz, phase rad], ...] (x_k = A cos(2 pi f t
    + phase); zero-amplitude slots skipped), record_s (the record used when the frequencies are
    incommensurate), d [m]; for a layer theta [rad], h [m]; measured: theta, h, u_top, d
    (u_top_dem is accepted for u_top, theta_deg for theta: harness FlowState.to_dict()).

``law_from_doc(doc, where, source) -> DemInput`` builds the continuum's :class:`BaseLaw` from it.
``law_from_run(run_dir) -> DemInput``: the run's forcing and its MEASURED flow state from
``RUN_DIR/flow_state.json``; for runs analysed before that file held the forcing, the
``drumrheo`` command passes the run's spec as ``spec_doc`` (read by the harness's one spec
parser) and the measured flow state is read from the first of

1. ``RUN_DIR/flow_state.json``: {"theta": rad, "h": m, "u_top": m/s, "d": m};
2. ``RUN_DIR/results.h5``, root attribute ``flow_state``: the same JSON object;
3. ``RUN_DIR/tracks.h5``, attribute ``flow`` (what ``drumrheo tracks RUN_DIR --out
   RUN_DIR/tracks.h5`` writes).

With a measured u_top the continuum is scaled with it: t_eta = 3 u_top / (2 tan(theta) g
cos(theta)), a_k = V_k / u_top.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from .tools.errors import InputError, check_range
from .params import MAX_COMPONENTS, BaseLaw, BaseOscillation



@dataclass(frozen=True)
class DemInput:
    law: BaseLaw
    name: str
    scene: str                       # "layer" | "drum"
    theta_deg: float | None          # the spec's layer inclination (None for a drum)
    h: float | None                  # the spec's layer depth
    d: float | None                  # grain diameter (mean)
    record: float | None
    measured: dict | None = None     # theta_deg, h, u_top, d, source (run only)
    source: dict = field(default_factory=dict)


def _num(v, fieldname, lo=None, hi=None, lo_open=True, unit=""):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(fieldname, v, "a number" + (f" [{unit}]" if unit else ""))
    return check_range(fieldname, v, lo, hi, lo_open=lo_open, unit=unit)


def _flow_dict(raw: dict, where: str) -> dict:
    if not isinstance(raw, dict):
        raise InputError("flow_state", raw, "a JSON object with theta, h, u_top, d", where)
    th = raw.get("theta")
    theta_deg = math.degrees(_num(th, f"{where}: theta", 0.0, math.pi / 2, unit="rad")) \
        if th is not None else _num(raw.get("theta_deg"), f"{where}: theta_deg", 0.0, 90.0, unit="deg")
    u = raw.get("u_top", raw.get("u_top_dem"))
    return {"u_top_estimator": str(raw.get("u_top_estimator", "surface_grains" if "u_top" not in raw
                                           else "unnamed")),
            "theta_deg": theta_deg,
            "h": _num(raw.get("h"), f"{where}: h", 0.0, 10.0, unit="m"),
            "u_top": _num(u, f"{where}: u_top", 0.0, 100.0, unit="m/s"),
            "d": _num(raw.get("d"), f"{where}: d", 0.0, 0.1, unit="m"),
            "source": where}


def run_flow_state(run_dir) -> dict:
    """The measured flow state of a run folder (see module docstring for where it is read)."""
    rd = Path(run_dir)
    j = rd / "flow_state.json"
    if j.is_file():
        try:
            return _flow_dict(json.loads(j.read_text()), str(j))
        except json.JSONDecodeError as exc:
            raise InputError("flow_state", str(j), "a JSON object", str(exc)) from None
    for fname, attr in (("results.h5", "flow_state"), ("tracks.h5", "flow")):
        f = rd / fname
        if not f.is_file():
            continue
        import h5py
        with h5py.File(f, "r") as h:
            v = h.attrs.get(attr)
        if v is None:
            continue
        if isinstance(v, bytes):
            v = v.decode()
        return _flow_dict(json.loads(v) if isinstance(v, str) else v, f"{f}:{attr}")
    raise InputError("RUN_DIR", str(rd), "a run folder with its measured flow state: flow_state.json, "
                     "results.h5 attribute flow_state, or tracks.h5 attribute flow "
                     "(theta, h, u_top, d)", "none found")


def law_from_doc(doc: dict, where: str, source: dict, measured: dict | None = None) -> DemInput:
    """A :class:`DemInput` from a document of the module's schema (``where`` names it in
    errors); ``measured``: the flow state measured elsewhere (else the document's own when it
    has a u_top, else none)."""
    if not isinstance(doc, dict):
        raise InputError(where, doc, "a JSON object (name, scene, forcing, record_s, d, ...)")
    forcing = doc.get("forcing")
    if not isinstance(forcing, list):
        raise InputError(f"{where}: forcing", forcing, "[[amplitude m, frequency Hz, phase rad], ...]")
    comps = []
    for i, c in enumerate(forcing):
        if not (isinstance(c, (list, tuple)) and len(c) == 3):
            raise InputError(f"{where}: forcing[{i}]", c, "[amplitude m, frequency Hz, phase rad]")
        A = _num(c[0], f"{where}: forcing[{i}][0] (amplitude)", 0.0, 0.05, lo_open=False, unit="m")
        if A == 0.0:                     # zero slots of a fixed-size table carry nothing
            continue
        f = _num(c[1], f"{where}: forcing[{i}][1] (frequency)", 0.0, 1000.0, unit="Hz")
        ph = _num(c[2], f"{where}: forcing[{i}][2] (phase)", -100.0, 100.0, lo_open=False, unit="rad")
        comps.append(BaseOscillation(f, displacement=A, phase=ph))
    if not comps:
        raise InputError(f"{where}: forcing", forcing, "at least one sinusoid of amplitude > 0",
                         "no base oscillation")
    if len(comps) > MAX_COMPONENTS:
        raise InputError(f"{where}: forcing", len(comps), f"at most {MAX_COMPONENTS} sinusoids")
    record = doc.get("record_s")
    try:
        law = BaseLaw(tuple(comps))
    except InputError:
        if record is None:
            raise
        law = BaseLaw(tuple(comps), record=_num(record, f"{where}: record_s", 0.0, 1e6, unit="s"))
    kind = str(doc.get("scene") or "drum")
    if measured is None and ("u_top" in doc or "u_top_dem" in doc):
        measured = _flow_dict(doc, where)
    # the geometry the document states (a spec's, or the measured one of a flow state file)
    th, h, d = doc.get("theta"), doc.get("h"), doc.get("d")
    theta_deg = None if th is None else math.degrees(
        _num(th, f"{where}: theta", 0.0, math.pi / 2, unit="rad"))
    h = None if h is None else _num(h, f"{where}: h", 0.0, 10.0, unit="m")
    d = None if d is None else _num(d, f"{where}: d", 0.0, 0.1, unit="m")
    if measured is not None and th is None and "theta_deg" in doc:
        theta_deg = measured["theta_deg"]
    return DemInput(law, str(doc.get("name", "")), kind,
                    theta_deg if kind == "layer" else None, h if kind == "layer" else None, d,
                    None if record is None else float(record), measured=measured, source=source)


def _flow_file_doc(rd: Path) -> dict | None:
    """``RUN_DIR/flow_state.json`` when it holds the forcing (else None)."""
    j = rd / "flow_state.json"
    if not j.is_file():
        return None
    try:
        doc = json.loads(j.read_text())
    except json.JSONDecodeError as exc:
        raise InputError("flow_state", str(j), "a JSON object", str(exc)) from None
    return doc if isinstance(doc, dict) and doc.get("forcing") else None


def law_from_run(run_dir, spec_doc: dict | None = None) -> DemInput:
    """The run's forcing and measured flow state (module docstring); ``spec_doc``: the run's
    spec in the module's schema, for runs whose flow_state.json does not hold the forcing."""
    rd = Path(run_dir)
    if not rd.is_dir():
        raise InputError("RUN_DIR", str(rd), "an existing run folder")
    doc = _flow_file_doc(rd)
    if doc is not None:
        j = rd / "flow_state.json"
        return law_from_doc({"name": rd.name, **doc}, str(j),
                            {"run": str(rd), "flow_state": str(j)})
    if spec_doc is None:
        raise InputError("RUN_DIR", str(rd), "a run whose flow_state.json holds its forcing "
                         "(drumrheo tracks RUN_DIR writes it), or given through drumrheo, "
                         "which reads the run's spec")
    meas = run_flow_state(rd)
    return law_from_doc(spec_doc, str(rd / "spec.toml"),
                        {"run": str(rd), "spec": str(rd / "spec.toml"),
                         "flow_state": meas["source"]}, measured=meas)
